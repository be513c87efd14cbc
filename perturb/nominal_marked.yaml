# the nominal plant, with the seed of a noise that is off: a perturbation file that changes nothing (the check of a
# controller assumption on the model itself)
noise: {seed: 2}
