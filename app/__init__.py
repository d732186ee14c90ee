"""The Choreo Studio desktop application: a thin Qt shell over ``core.project.Project``."""
