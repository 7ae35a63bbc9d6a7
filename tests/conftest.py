"""Session set-up for every test: Lava (where installed) is made importable first.

Lava's message infrastructure sets multiprocessing's start method when first imported, which
fails once anything (a tqdm bar's lock, joblib) has fixed it; ``prepare_lava`` runs before any
test can do that, whatever order the tests run in.
"""

import importlib.util

if importlib.util.find_spec("lava") is not None:
    from snn_deploy.lava.env import prepare_lava

    prepare_lava()
