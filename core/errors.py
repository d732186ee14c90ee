"""Errors the engine raises for bad input; each message names the file and the problem."""


class ChoreoError(Exception):
    """Base class: a problem with the user's input, safe to show as one line."""


class BVHError(ChoreoError):
    """A BVH file that cannot be read."""


class HierarchyMismatch(ChoreoError):
    """A dance whose skeleton hierarchy differs from the library's."""


class AudioError(ChoreoError):
    """A song that cannot be decoded or has no usable beats."""


class LibraryError(ChoreoError):
    """A library that cannot be built, read or used for a song."""


class Cancelled(ChoreoError):
    """Long work the user cancelled (an import, a graph build)."""
