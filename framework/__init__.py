"""Execution monitoring of contact-rich robot manipulation (see docs/architecture.md).

``Trial`` and ``is_success`` (framework.trial) are loaded on first use, so that importing
the package (``python -m framework`` starts here) imports nothing heavy."""
__all__ = ["Trial", "is_success"]
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in __all__:
        from framework import trial

        return getattr(trial, name)
    raise AttributeError(f"module 'framework' has no attribute {name!r}")
