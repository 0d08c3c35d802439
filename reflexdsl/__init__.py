"""reflexdsl: a declarative reflex-topology language and compiler for muscle-driven walking."""

__version__ = "0.1.0"
