# @package _global_
# The paper's online reference (the "PPO" bars and lines of its figures): PPO trained on the 200 training
# levels [0, 200) for 25M steps (conf/ppo.yaml, the paper's PPO table), 16 games x 3 seeds, scored on train
# and test levels. It runs with gendgrl-ppo (gendgrl.online.ppo), not gendgrl-train, which refuses it:
#   gendgrl-ppo -m +experiment=ppo_reference hydra/launcher=slurm
#   gendgrl-report multirun/train/<offline sweep> multirun/ppo/<date>    # PPO drawn beside the offline runs
# The PPO runs that collected the paper's datasets (seeds 0-2, the same levels) are this experiment too.
command: gendgrl-ppo  # gendgrl.config_checks.check_run_config: gendgrl-train stops on it, naming this command
env:
  splits:
    train: {name: train, start: 0, stop: 200}
report:
  experiment: ppo_reference
hydra:
  sweeper:
    params:
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2
