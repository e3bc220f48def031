# A SLURM cluster through submitit:
#   python train.py -m experiment=expert_1m hydra/launcher=slurm hydra.launcher.partition=gpu
#   python train.py -m experiment=expert_1m hydra/launcher=slurm hydra.launcher.dry_run=true   # the plan only
# Before submitting it prints the plan: runs, jobs, arrays, GPUs and GPU-hours at most (docs/experiments.md).
# Arrays: SLURM refuses an array larger than its MaxArraySize (read from `scontrol show config`, or set
# max_array_size), so a larger sweep is submitted as several arrays that share array_parallelism.
# Preemption and time limits: SLURM sends submitit's signal (USR2, signal_delay_s before the limit); the job
# saves its state, requeues itself (up to max_num_timeout times for time limits, always for preemption) and the
# requeued job resumes from checkpoints/last.ckpt in the same run folder (every job runs with ckpt_path=last).
# The trainer picks the GPU a job sees (gpus_per_node of them are requested).
_target_: hydra_plugins.gendgrl_launchers.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
partition: null
account: null
qos: null
gpus_per_node: 1
cpus_per_task: 8          # per job: packed runs share them (each gets threads=cpus_per_task/runs)
mem_gb: 32                # per job
timeout_min: 240          # per job; a longer run is requeued from its checkpoint (see max_num_timeout)
array_parallelism: 64     # jobs of the sweep running at the same time, across all of its arrays
max_array_size: null      # null: the cluster's MaxArraySize (scontrol show config); or set it here
runs_per_gpu: 1           # runs packed into one job per GPU (each its own process, folder, checkpoint)
dry_run: false            # true: print the plan, submit nothing
gpu_benchmark: null       # bench_gpu result for the GPU-hours estimate; null: benchmarks/results/gpu.json
signal_delay_s: 120       # the preemption/timeout signal comes this long before the kill: time to checkpoint
max_num_timeout: 20       # requeues after hitting the time limit (preemptions are not counted)
setup: null               # shell lines run before the job, e.g. ["source .venv/bin/activate"]
additional_parameters: {} # more #SBATCH lines, e.g. {constraint: a100, mail-user: me@lab.org}
# the rest of hydra-submitit-launcher's SLURM fields
tasks_per_node: 1
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
