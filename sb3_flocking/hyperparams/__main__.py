"""``python -m sb3_flocking.hyperparams``: write ``ddpg.yml`` from the settings."""

from sb3_flocking.atomic import atomic_write_text
from sb3_flocking.hyperparams import DDPG_FILE, ddpg_yaml

atomic_write_text(DDPG_FILE, ddpg_yaml())
print(DDPG_FILE)
