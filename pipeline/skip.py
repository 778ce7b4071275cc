"""`SkipObject`: raised by per-object work for bad input; the stage records the object in `skipped` with the reason."""


class SkipObject(Exception):
    """Bad input for one object (or view): skip it, record why, go on with the others."""
