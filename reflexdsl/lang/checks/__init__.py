"""Checks on a built topology: one function per rule, each reporting one diagnostic code, listed in
registry.RULES with its stage.  declarations.py and references.py/values.py hold the first two stages,
slots.py the residual-slot stage on the resolved topology."""
