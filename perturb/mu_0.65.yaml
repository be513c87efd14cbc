mu_scale: 0.65
