"""``python -m sb3_flocking.hyperparams``: write ``ddpg.yml`` from the settings."""

from sb3_flocking.hyperparams import DDPG_FILE, ddpg_yaml

DDPG_FILE.write_text(ddpg_yaml())
print(DDPG_FILE)
