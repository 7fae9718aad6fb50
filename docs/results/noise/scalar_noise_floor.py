#!/usr/bin/env python3
"""The scalar noise-floor model of docs/method.md §6.1 LS-6b (standard library only).

A P loop x_{k+1} = x_k + rho u_{k-D}, u_k = -g y_k, g = lambda T = 0.05 (lambda = 5 1/s, T = 10 ms),
on a measurement m_k = x_k + n_k with i.i.d. unit noise; y is the estimate the law uses:
  raw      y = m
  lowpass  y += a (m - y)                        (a filter of the estimate inside the loop)
  ab       alpha-beta predictor, alpha 0.5, beta 0.1 (LS-5, vcc_lsq_filt)
  command  y = y^- + a (m - y^-), y^- = y + u_{k-1} (predicted with the law's own command, LS-6b)
Prints the stationary deviation of x (units of the noise deviation).
Usage: python3 docs/results/noise/scalar_noise_floor.py [G]   (G = lambda T, default 0.05;
       0.025 is the 5 ms frame period, 0.1 the 20 ms one)
"""
import math
import random
import sys

G = float(sys.argv[1]) if len(sys.argv) > 1 else 0.05
N = 200_000


def floor(kind, a=1.0, rho=1.0, delay=0, seed=0):
    rng = random.Random(seed)
    x, y, v, u = 0.0, None, 0.0, 0.0
    pending = [0.0] * delay
    acc, cnt = 0.0, 0
    for k in range(N):
        m = x + rng.gauss(0.0, 1.0)
        if y is None:
            y = m
        elif kind == "raw":
            y = m
        elif kind == "lowpass":
            y += a * (m - y)
        elif kind == "ab":
            yp = y + v
            r = m - yp
            y = yp + 0.5 * r
            v += 0.1 * r
        elif kind == "command":
            yp = y + u
            y = yp + a * (m - yp)
        u = -G * y
        pending.append(u)
        x += rho * pending.pop(0)
        if k > 1000:
            acc += x * x
            cnt += 1
    return math.sqrt(acc / cnt)


def main():
    print(f"raw: {floor('raw'):.3f} (theory sqrt(g/(2-g)) = {math.sqrt(G / (2 - G)):.3f})")
    for a in (0.5, 0.3, 0.2, 0.1, 0.05):
        print(f"lowpass a={a}: {floor('lowpass', a):.3f}")
    print(f"alpha-beta 0.5/0.1: {floor('ab'):.3f}")
    for a in (0.2, 0.1, 0.05):
        print(f"command a={a}: {floor('command', a):.3f}")
    for rho in (0.3, 3.3):
        print(f"rho={rho}: raw {floor('raw', rho=rho):.3f}, command a=0.1 {floor('command', 0.1, rho=rho):.3f}")
    for d in (2, 4, 11):
        print(f"delay {d} frames: raw {floor('raw', delay=d):.3f}, command a=0.1 {floor('command', 0.1, delay=d):.3f}")


if __name__ == "__main__":
    main()
