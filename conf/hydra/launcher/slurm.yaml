# A SLURM cluster through submitit: one array job per sweep, at most array_parallelism running at once.
#   python train.py -m experiment=expert_1m hydra/launcher=slurm hydra.launcher.partition=gpu
# Preemption and time limits: SLURM sends submitit's signal (USR2, signal_delay_s before the limit); the job
# saves its state, requeues itself (up to max_num_timeout times for time limits, always for preemption) and the
# requeued job resumes from checkpoints/last.ckpt in the same run folder (every job runs with ckpt_path=last).
# On GPU nodes add trainer=gpu (gpus_per_node GPUs are requested; the trainer decides what it uses).
defaults:
  - submitit_slurm
_target_: hydra_plugins.gendgrl_launchers.SlurmLauncher
partition: null
account: null
qos: null
gpus_per_node: 1
cpus_per_task: 8
mem_gb: 32
timeout_min: 240          # per job; a longer run is requeued from its checkpoint (see max_num_timeout)
array_parallelism: 64     # jobs of the sweep running at the same time
signal_delay_s: 120       # the preemption/timeout signal comes this long before the kill: time to checkpoint
max_num_timeout: 20       # requeues after hitting the time limit (preemptions are not counted)
setup: null               # shell lines run before the job, e.g. ["source .venv/bin/activate"]
