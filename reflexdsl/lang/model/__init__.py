"""The model of a topology: the pydantic `Topology` (topology.py), the parameter names every literal gets
(names.py), the structure hash (fingerprint.py) and the musculoskeletal bodies a file may name (bodies.py).
Every other stage of the language imports these; they import only `lang.diagnostics`."""
