"""Tools around the pipeline: fmt (canonical formatting), scone (SCONE import), graph (networkx view), render
(Fig. 1(b1)-style drawing), emit (the JSON plan and the summary of `compile --emit`), paramfile (parameter
files).  They may import every stage except the checks and `lang.api`."""
