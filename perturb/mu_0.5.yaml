mu_scale: 0.5
