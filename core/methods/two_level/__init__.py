"""The two-level choreographer of Cheng & Wang (2024), trained on motion alone.

Its parts, one module each:

    words      dance words: segments with at most one motion emphasis, and their phase
    pose       the per-frame pose vector the models read, and mirror augmentation
    models     the segment autoencoder (Holden et al. 2016 style) and the next-word transformer

PyTorch is an optional extra (``choreo-studio[transformer]``); ``words`` and ``pose``
need only numpy, ``models`` imports torch.
"""
