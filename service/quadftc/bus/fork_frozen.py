"""Imported by the plant fork server last, after every other module it preloads: moves what they
made out of the garbage collector's reach (gc.freeze), for the forks to share.

Why: a collection in a fork walks every object it inherited and writes to each one's header, so
it copies every page of the server's heap. A run's process did that within its first steps: 67 ms
of CPU and 4,700 page faults before it started flying, against 18 ms and 1,400 frozen.
"""

import gc

gc.freeze()
