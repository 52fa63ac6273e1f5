"""Fault campaigns: many independent lock-step flights over a grid and seeded draws of faults,
initial states, references and controller settings, flown on a Dask cluster (embedded, or one
of other hosts), with a results table, tolerance maps and a summary."""
