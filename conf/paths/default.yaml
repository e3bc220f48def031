root_dir: ${oc.env:PROJECT_ROOT,.}
# where datasets live: raw episode folders and converted stores. Set once, or export GENDGRL_DATA_DIR.
data_dir: ${oc.env:GENDGRL_DATA_DIR,${paths.root_dir}/data}
log_dir: ${paths.root_dir}/outputs
output_dir: ${hydra:runtime.output_dir}
