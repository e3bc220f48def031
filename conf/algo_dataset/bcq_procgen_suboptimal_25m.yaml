# @package algo
# BCQ on procgen_suboptimal_25m: the paper's table (its own sweep on 1M uniformly sampled transitions).
batch_size: 512
