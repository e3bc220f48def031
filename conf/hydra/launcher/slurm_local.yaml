# The cluster path on this machine (submitit's local executor): same jobs, signals, requeue and packing
# (runs_per_gpu) as hydra/launcher=slurm, for smoke tests. It starts every job of the sweep at once (no
# arrays, no job limit): use hydra/launcher=local for real local sweeps.
#   python train.py -m experiment=expert_1m env.game=miner seed=0 algo=bc hydra/launcher=slurm_local
# (the fields of hydra-submitit-launcher's submitit_local, plus max_num_timeout, runs_per_gpu and dry_run;
# the local executor sends the preemption/timeout signal 30 s before timeout_min)
_target_: hydra_plugins.gendgrl_launchers.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60
cpus_per_task: null
gpus_per_node: null
tasks_per_node: 1
mem_gb: null
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
max_num_timeout: 3        # requeues after hitting the time limit
runs_per_gpu: 1           # runs per job (per GPU when gpus_per_node is set)
dry_run: false
gpu_benchmark: null       # bench_gpu result for the GPU-hours estimate; null: benchmarks/results/gpu.json
