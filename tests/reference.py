"""Independent NumPy references the library is tested against (no jaxnav code used here)."""

import numpy as np


def kalman_filter(A, B, H, Q, R, m0, P0, ys, us, mask):
    """Textbook KF, predict-then-update; mask (T,) bool; returns means, covs, loglik."""
    m, P = m0.copy(), P0.copy()
    means, covs, ll = [], [], 0.0
    for k in range(len(ys)):
        m = A @ m + B @ us[k]
        P = A @ P @ A.T + Q
        if mask[k]:
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            v = ys[k] - H @ m
            ll += -0.5 * (v @ np.linalg.solve(S, v) + np.linalg.slogdet(2 * np.pi * S)[1])
            m = m + K @ v
            P = P - K @ S @ K.T
        means.append(m)
        covs.append(P)
    return np.array(means), np.array(covs), ll


def dense_joint(A, B, H, Q, R, m0, P0, us, T):
    """Mean and covariance of the stacked (x_0..x_T, y_1..y_T) of the linear-Gaussian model.

    x_k = A x_{k-1} + B u_{k-1} + w_k: x = M z + c with z = (x_0, w_1..w_T) independent.
    """
    n = A.shape[0]
    M = np.zeros(((T + 1) * n, (T + 1) * n))
    c = np.zeros((T + 1) * n)
    M[:n, :n] = np.eye(n)
    c[:n] = m0
    for k in range(1, T + 1):
        M[k * n:(k + 1) * n] = A @ M[(k - 1) * n:k * n]
        M[k * n:(k + 1) * n, k * n:(k + 1) * n] += np.eye(n)
        c[k * n:(k + 1) * n] = A @ c[(k - 1) * n:k * n] + B @ us[k - 1]
    Z = np.zeros(((T + 1) * n, (T + 1) * n))
    Z[:n, :n] = P0
    for k in range(1, T + 1):
        Z[k * n:(k + 1) * n, k * n:(k + 1) * n] = Q
    Cx = M @ Z @ M.T
    Hb = np.kron(np.eye(T), H)  # y_k = H x_k, k = 1..T
    Sel = np.zeros((T * n, (T + 1) * n))
    Sel[:, n:] = np.eye(T * n)
    Cxy = Cx @ Sel.T @ Hb.T
    Cy = Hb @ Sel @ Cx @ Sel.T @ Hb.T + np.kron(np.eye(T), R)
    my = Hb @ Sel @ c
    return c, Cx, my, Cy, Cxy


def dense_posterior(A, B, H, Q, R, m0, P0, ys, us, mask):
    """Exact smoothing moments of x_0..x_T and log p(observed ys) by dense conditioning."""
    T, m = ys.shape
    n = A.shape[0]
    mx, Cx, my, Cy, Cxy = dense_joint(A, B, H, Q, R, m0, P0, us, T)
    obs = np.repeat(mask, m)
    yv = ys.reshape(-1)[obs]
    Cyo = Cy[np.ix_(obs, obs)]
    K = Cxy[:, obs] @ np.linalg.inv(Cyo)
    mean = mx + K @ (yv - my[obs])
    cov = Cx - K @ Cxy[:, obs].T
    v = yv - my[obs]
    ll = -0.5 * (v @ np.linalg.solve(Cyo, v) + np.linalg.slogdet(2 * np.pi * Cyo)[1])
    means = mean.reshape(T + 1, n)
    covs = np.array([cov[k * n:(k + 1) * n, k * n:(k + 1) * n] for k in range(T + 1)])
    return means, covs, ll


def random_linear_model(rng, n, m, p, T):
    """A random stable linear-Gaussian model with controls and a random measurement mask."""
    A = rng.normal(size=(n, n))
    A = 0.9 * A / max(1.0, np.abs(np.linalg.eigvals(A)).max())
    B = rng.normal(size=(n, p))
    H = rng.normal(size=(m, n))
    Lq = rng.normal(size=(n, n)) * 0.3
    Lr = rng.normal(size=(m, m)) * 0.3
    Q = Lq @ Lq.T + 0.05 * np.eye(n)
    R = Lr @ Lr.T + 0.1 * np.eye(m)
    Lp = rng.normal(size=(n, n))
    P0 = Lp @ Lp.T + 0.5 * np.eye(n)
    m0 = rng.normal(size=n)
    us = rng.normal(size=(T, p))
    ys = rng.normal(size=(T, m)) * 2
    mask = rng.random(T) > 0.3
    return A, B, H, Q, R, m0, P0, ys, us, mask


def _jacobian(fn, x, eps=1e-6):
    """Central finite differences of fn at x."""
    cols = [(np.asarray(fn(x + eps * e)) - np.asarray(fn(x - eps * e))) / (2 * eps) for e in np.eye(x.shape[0])]
    return np.stack(cols, axis=1)


def linearized_kalman_filter(f, h, Q, R, x_nom, m0, P0, ys, us, mask):
    """The open-loop (linearized) KF about the free trajectory x_nom_k = f(x_nom_{k-1}, u_k) from
    x_nom: the error δ = x − x_nom propagated by the finite-difference Jacobians at the nominal;
    returns the means x_nom_k + δ̂_k (T, n)."""
    xn, d, P = np.asarray(x_nom, float), np.asarray(m0 - x_nom, float), P0.copy()
    means = []
    for k in range(len(ys)):
        F = _jacobian(lambda x: f(x, us[k]), xn)
        xn = np.asarray(f(xn, us[k]))
        d, P = F @ d, F @ P @ F.T + Q
        if mask[k]:
            H = _jacobian(h, xn)
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            d = d + K @ (ys[k] - np.asarray(h(xn)) - H @ d)
            P = P - K @ S @ K.T
        means.append(xn + d)
    return np.array(means)


def given_matrix_eks(f, h, Q, R, F, m0, P0, ys, us, mask):
    """EKF and RTS smoother whose transition matrices are given, F (T, n, n); the mean runs the
    nonlinear f, the update linearizes h by finite differences. Returns the filtered and the
    smoothed means (T, n) each."""
    m, P = np.asarray(m0, float), P0.copy()
    fm, fP, pm, pP = [], [], [], []
    for k in range(len(ys)):
        m, P = np.asarray(f(m, us[k])), F[k] @ P @ F[k].T + Q
        pm.append(m), pP.append(P)
        if mask[k]:
            H = _jacobian(h, m)
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            m, P = m + K @ (ys[k] - np.asarray(h(m))), P - K @ S @ K.T
        fm.append(m), fP.append(P)
    sm = [fm[-1]]
    for k in range(len(ys) - 2, -1, -1):
        G = fP[k] @ F[k + 1].T @ np.linalg.inv(pP[k + 1])
        sm.append(fm[k] + G @ (sm[-1] - pm[k + 1]))
    return np.array(fm), np.array(sm[::-1])
