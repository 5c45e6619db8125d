"""What the workers' fork server (`launch`) imports before it forks any worker: the stages and
the numba kernels the command uses (loaded from their cache, or compiled into it), so that
every worker starts with them. Not matplotlib (0.7 s before the first worker could start): a
worker imports it when it draws its first figure, and the last target's figures are drawn by
the main process (`stages.figures`). Importing this module does that work; nothing else imports it.

The server ends with the main process (its workers, each holding the server alive, end with
the server): without that, a main process killed outright would leave them all behind."""

import os  # noqa: I001 - the server's first lines, before anything heavy

from .processes import MAIN_PID_VARIABLE, die_with_parent

die_with_parent(int(os.environ[MAIN_PID_VARIABLE]) if os.environ.get(MAIN_PID_VARIABLE, "").isdigit() else None)

from .kernel_cache import KERNELS_VARIABLE, PRELOADED  # noqa: E402
from .model.warmup import compile_kernels  # noqa: E402

groups = os.environ.get(KERNELS_VARIABLE, ",".join(PRELOADED)).split(",")
if groups == ["chart"]:  # `shimmy chart`: its workers' grid work alone (no pandas, no other stage)
    from .analysis import chart_grid  # noqa: E402, F401
else:
    from .stages import registry  # noqa: E402, F401

    dict(registry.STAGES)  # every stage module imported (pandas, scipy, numba with them)

import joblib.externals.loky.process_executor  # noqa: E402, F401 - each worker's own loop: 0.25 s otherwise

try:  # the kernels the command uses (launch names them): a cold cache compiles no others
    compile_kernels(groups=groups)
except Exception:  # noqa: BLE001 - a worker then loads (or compiles) a kernel itself on its first call
    pass
