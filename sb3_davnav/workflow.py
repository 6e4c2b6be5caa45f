"""The names the researcher's workflow had before it was split by concept; kept for the
scripts that import them from here (``tools/probe.py``, older notebooks).

Each name is defined in its own module, and new code should import it from there:

==================================================  =====================================
``train_config``, ``train_config_from_zoo``,        :mod:`sb3_davnav.run_config`
``TrainConfig``, ``QUICKSTART_TIMESTEPS``
``run_training``, ``TrainResult``                   :mod:`sb3_davnav.train`
``load_zoo_config``                                 :mod:`sb3_davnav.zoo`
``record_episodes``                                 :mod:`sb3_davnav.record`
``InputError``                                      :mod:`sb3_davnav.common.errors`
``_set_threads`` (``set_threads``)                  :mod:`sb3_davnav.common.threads`
==================================================  =====================================

The command line is :mod:`sb3_davnav.cli`.
"""

from __future__ import annotations

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.threads import set_threads
from sb3_davnav.record import record_episodes
from sb3_davnav.train import (
    QUICKSTART_TIMESTEPS,
    TrainConfig,
    TrainResult,
    run_training,
    train_config,
    train_config_from_zoo,
)
from sb3_davnav.zoo import load_zoo_config

__all__ = [
    "InputError",
    "TrainConfig",
    "train_config",
    "train_config_from_zoo",
    "load_zoo_config",
    "run_training",
    "TrainResult",
    "record_episodes",
    "QUICKSTART_TIMESTEPS",
]

# tools/probe.py sets its threads with the name this function had here.
_set_threads = set_threads
