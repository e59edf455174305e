"""Independent references for the safety tests: the platoon simulated in absolute coordinates,
one vehicle at a time, with the controller written out term by term."""

from __future__ import annotations

import math

import numpy as np


def simulate_absolute(
    top, model, K, w, *, h=0.0, ff="none", d=0, filtered=False, r=5.0, v0=20.0, spacing="own"
):
    """Spacing errors ``e_i(t) = p_{i−1} − p_i − r − h v_i`` of the string driven by the leader's
    input ``w`` (absolute states, loops over vehicles and neighbours). ``spacing="own"``: the
    desired gap to neighbour ``j`` is ``(i − j)(r + h v_i)``; ``"cumulative"``: the sum of the
    gaps in between, ``Σ_{k=j+1..i} (r + h v_k)`` (negated for ``j > i``), and a pinned
    follower predicts the delayed leader with its received input held."""
    N = top.n
    A = np.asarray(model.A)
    B = np.asarray(model.B)[:, 0]
    K = np.ravel(np.asarray(K, dtype=float))
    T = model.sampling_time
    H = np.asarray(top.H)
    n = A.shape[0]
    x = np.zeros((N + 1, n))
    x[:, 1] = v0
    for i in range(1, N + 1):
        x[i, 0] = -i * (r + h * v0)
    uf = np.zeros(N + 1)
    hist, X0, E = [], [], []
    a = math.exp(-T / h) if filtered else None
    Ainv = np.linalg.inv(A)
    for t in range(len(w)):
        X0.append(x[0].copy())
        E.append([x[i - 1, 0] - x[i, 0] - r - h * x[i, 1] for i in range(1, N + 1)])

        def leader_seen(i, x=x, t=t):
            if i == 1 or d == 0:
                return x[0]
            past = X0[t - d] if t >= d else np.linalg.matrix_power(Ainv, d - t) @ X0[0]
            # "cumulative": the received input held over the delay; "own": the model alone
            held = w[t - d] if (t >= d and spacing == "cumulative") else 0.0
            pred = np.linalg.matrix_power(A, d) @ past
            for k in range(1, d + 1):
                pred = pred + np.linalg.matrix_power(A, k - 1) @ B * held
            return pred

        def qhat(i, x=x):
            q = np.zeros(n)
            for j in range(N + 1):
                if j == i:
                    continue
                aij = -H[i - 1, j - 1] if j > 0 else H[i - 1].sum()
                if aij == 0:
                    continue
                diff = (x[j] if j > 0 else leader_seen(i, x)) - x[i]
                if spacing == "own":
                    diff[0] -= (i - j) * (r + h * x[i, 1])
                    if n >= 3:
                        diff[1] -= (i - j) * h * x[i, 2]
                else:
                    sign = 1.0 if j < i else -1.0
                    for k in range(min(i, j) + 1, max(i, j) + 1):
                        diff[0] -= sign * (r + h * x[k, 1])
                        if n >= 3:
                            diff[1] -= sign * h * x[k, 2]
                q += aij * diff
            return q

        def received(i, u, t=t):
            if ff == "none":
                return 0.0
            if d == 0:
                return u[i - 1] if ff == "predecessor" else w[t]
            src = 0 if ff == "leader" else i - 1
            return hist[t - d][src] if t >= d else 0.0

        u = np.zeros(N + 1)
        u[0] = w[t]
        if filtered:
            u[1:] = uf[1:]
            new = uf.copy()
            for i in range(1, N + 1):
                new[i] = a * uf[i] + (1 - a) * (K @ qhat(i) + received(i, u))
            uf = new
        else:
            for i in range(1, N + 1):
                u[i] = K @ qhat(i) + received(i, u)
        hist.append(u.copy())
        x = x @ A.T + np.outer(u, B)
    return np.array(E)


def pf_euler_link(K, T, theta):
    """Closed form of the predecessor-following link of the Euler double integrator at
    constant spacing: ``Γ = T²C / ((z − 1)² + T²C)``, ``C = k_p + k_v (z − 1)/T``; and
    ``W = T² / ((z − 1)² + T²C)``, the transfer ``w → e_1``."""
    kp, kv = np.ravel(K)
    z = np.exp(1j * np.asarray(theta))
    C = kp + kv * (z - 1) / T
    den = (z - 1) ** 2 + T * T * C
    return T * T * C / den, T * T / den
