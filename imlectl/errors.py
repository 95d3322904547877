"""The error hierarchy. The CLI turns each of these into one red line and exit code 2."""


class ImlectlError(Exception):
    """Base class of every error a user can cause and fix."""


class ConfigError(ImlectlError):
    """A preset, an override or an option value is invalid."""


class ArtifactError(ImlectlError):
    """An artifact folder is missing, of the wrong kind, or fails validation."""


class DataError(ImlectlError):
    """Input data (an HDF5 file, a download) is malformed."""
