"""The TD3 navigation policy: training, evaluation and the shipped actor."""
