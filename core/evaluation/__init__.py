"""Evaluations and benchmarks (``posetrace eval``, ``posetrace bench``): nothing else imports them."""
