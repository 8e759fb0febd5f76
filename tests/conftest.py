import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pdav._jax  # noqa: E402,F401  (float64 before any test builds arrays; `import pdav` is lazy)

from hypothesis import settings  # noqa: E402

# JAX compiles on a function's first call; wall-clock deadlines would measure that, not the test
settings.register_profile("pdav", deadline=None, max_examples=40)
settings.load_profile("pdav")
