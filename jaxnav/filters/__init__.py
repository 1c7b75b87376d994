"""Filters: Gaussian (EKF, UKF and their block forms), particle (bootstrap, UPF, RBPF, RBUPF), adaptive and NN-aided."""
