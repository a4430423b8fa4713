"""``astw.Config``: the ASTW parameters of SPEC.md section 2, defined and checked once, in the
engine (``rust/astw-py/src/config.rs``)."""

from ._astw import Config

__all__ = ["Config"]
