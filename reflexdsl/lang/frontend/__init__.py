"""The front end: text → syntax tree (reflex.lark, syntax.py: parse, syntax diagnostics, comments kept)
→ `Topology` (build.py).  Imports only the model and `lang.diagnostics`."""
