"""The package version, a leaf so that any module (the store writer's manifest) can read it without a circle."""

__version__ = "0.1.0"
