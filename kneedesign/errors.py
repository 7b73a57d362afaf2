"""Error hierarchy: one root, one subclass per stage. The CLI maps them to exit codes."""


class KneedesignError(Exception):
    """Root of every error kneedesign raises on purpose."""

    exit_code = 2


class ParameterError(KneedesignError):
    """Bad user input: unknown parameter, non-numeric value, out of range (exit 2)."""


class InputFileError(KneedesignError):
    """A bad input file (config, study, load log): names the file, line or column (exit 2)."""


class GeometryError(KneedesignError):
    """A part failed to become a valid manifold (exit 2)."""


class DesignCheckError(KneedesignError):
    """A design check failed under --strict (exit 3)."""

    exit_code = 3
