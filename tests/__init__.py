"""The test suite is a package, as is each of its folders: pytest then imports every test module by
its full name (`tests.bus.test_bus_cosim`) and puts the repository root on sys.path, so shared
helpers import as `tests.service.helpers` and `python -m tests.service.bench_latency` runs."""
