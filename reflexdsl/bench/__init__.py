"""Benchmarks that measure ratios side by side in one run and return them as rows (dataclasses):
kernel (compiled kernel vs the reference interpreter), env (walker env vs raw MuJoCo stepping), eval (evaluation
episodes one env at a time vs the vector env), train (training throughput). `reflexdsl bench` prints them as
tables or JSON; docs/PERFORMANCE.md records them by hand with the date and the machine.
"""
