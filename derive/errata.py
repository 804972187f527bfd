"""Errata of the paper's printed equations (1)-(57), against this derivation.

Each entry: equation number(s), what is printed, what the derivation gives, and the
kind: ``typo`` (a misprint that the paper's own geometry or later steps contradict and
that a careful reader would fix without changing the model) or ``dynamics`` (taken as
printed, it changes the model's behaviour: a wrong coefficient, sign, term or factor).
The printed side is quoted from the paper; the derived side restates what
``generated/EQUATIONS.md`` prints from the derivation, and the entries that change the
dynamics are pinned by ``tests/test_derivation.py`` (yaw authority, inertias, wheel rates,
friction, the centripetal terms).

Equations not listed ((1)-(5), (7)-(9), (11), (12), (17), (19), (21), (23)-(24),
(26)-(27), (30), (33), (40)-(42), (53)-(54)) agree with the derivation.
"""

#: (equations, printed, derived, kind)
ERRATA = (
    ("(6)", r"$\dot x_L\cos\theta + \dot y_L\sin\theta = r\dot y_L$",
     r"$= r\dot\gamma_L$", "typo"),
    ("(10)", r"$\dot x_c\cos\theta - \dot y_c\sin\theta = \dot x$",
     r"$v = \dot x_c\cos\theta + \dot y_c\sin\theta$ (sign of the second term)", "typo"),
    ("(13)-(14)", r"$v_L = \dot\theta(R + d)$, $v_R = \dot\theta(R - d)$",
     r"$v_L = \dot\theta(R - d/2)$, $v_R = \dot\theta(R + d/2)$ (half track; the left wheel is on "
     r"the inside of a counter-clockwise turn)", "dynamics"),
    ("(15)-(16)", r"$\dot\gamma_L = (\dot x + \dot\theta d)/r$, $\dot\gamma_R = (\dot x - \dot\theta d)/r$",
     r"$\dot\gamma_L = (v - \tfrac{d}{2}\dot\theta)/r$, $\dot\gamma_R = (v + \tfrac{d}{2}\dot\theta)/r$: "
     r"$d$ for $d/2$ and both signs swapped; contradicts the paper's own (8)-(9). Firmware using "
     r"the printed form turns the wrong way at twice the rate", "dynamics"),
    ("(18)", r"$\tfrac12 m(\vec v_b^T \times \vec v_b)$", r"$\tfrac12 m\,\vec v_b^T\vec v_b$ (a dot product)",
     "typo"),
    ("(20)", r"$I_b = \mathrm{diag}\{I_{\hat x}, I_{\hat y}, I_{\hat\tau}\}$", r"$I_{\hat z}$ for $I_{\hat\tau}$",
     "typo"),
    ("(22)", r"$\dot x_b = \dot x_c - \dot\alpha L\cos\alpha\cos\theta - \dots$",
     r"$\dot x_b = \dot x_c + \dot\alpha L\cos\alpha\cos\theta - \dot\theta L\sin\alpha\sin\theta$ "
     r"(derivative of (3))", "dynamics"),
    ("(25)", r"${}^B_C R(\alpha) \times \vec\omega_c$",
     r"${}^B_C R(\alpha)\,\vec\omega_c$: a matrix-vector product, not a cross product; the "
     r"result printed is right", "typo"),
    ("(28)", r"$\tfrac{m}{2}\dot\theta L^2\sin^2\alpha$ and $m\dot x_c\dot\alpha L\cos\alpha\sin\theta$",
     r"$\tfrac{m}{2}\dot\theta^2 L^2\sin^2\alpha$ and $m\dot x_c\dot\alpha L\cos\alpha\cos\theta$", "dynamics"),
    ("(29)", r"$0.5 I_{\hat z}\dot\alpha^2$; $\dot\gamma_r$",
     r"$0.5 I_{\hat y}\dot\alpha^2$ (pitch inertia, not yaw); $\dot\gamma_R$", "dynamics"),
    ("(31)", "inherits (28)-(29)", r"$\mathcal L = T - V$ with the corrected (28)-(29)", "dynamics"),
    ("(32)", r"$q = (x_c, y_c, \alpha, \theta, \dot\gamma_L, \dot\gamma_R)$",
     r"$q = (x_c, y_c, \alpha, \theta, \gamma_L, \gamma_R)$: coordinates are the wheel angles, not rates",
     "typo"),
    ("(34)-(35), (37)", r"$Q_1 = Q_2 = Q_4 = 0$",
     r"$Q_{x} = F_d\cos\theta$, $Q_{y} = F_d\sin\theta$, $Q_\theta = \tau_d$: the disturbances of "
     r"Section 7 act on the model but are never written into it", "dynamics"),
    ("(36)", r"$Q_3 = -(Q_5 = Q_6)$",
     r"$Q_\alpha = -(\tau_L + \tau_R) + c(\dot\gamma_L - \dot\alpha) + c(\dot\gamma_R - \dot\alpha) + F_d L\cos\alpha$",
     "typo"),
    ("(43)", r"$\partial(\dot x_c\sin\theta + \dot y_c\cos\theta)/\partial\dot q_i$",
     r"$\partial(-\dot x_c\sin\theta + \dot y_c\cos\theta)/\partial\dot q_i$ (as in (11)); as printed "
     r"the lateral constraint is wrong for every heading but multiples of $\pi/2$", "dynamics"),
    ("(44)", r"$\ddot\alpha mL\cos\alpha\sin\theta$, $-\dot\alpha^2 mL\sin\alpha\sin\theta$, "
             r"$\dot\alpha\dot\theta$ terms, $+\lambda_3\sin\theta$",
     r"$\ddot\alpha mL\cos\alpha\cos\theta$, $-\dot\alpha^2 mL\sin\alpha\cos\theta$, "
     r"$-2\dot\alpha\dot\theta mL\cos\alpha\sin\theta$, $-\lambda_3\sin\theta$", "dynamics"),
    ("(45)", r"$\ddot\theta mL\sin\alpha\sin\theta$, $+\dot\theta^2 mL\sin\alpha\cos\theta$, three $\dot\alpha\dot\theta$ terms",
     r"$\ddot\theta mL\sin\alpha\cos\theta$, $-\dot\theta^2 mL\sin\alpha\sin\theta$, "
     r"$+2\dot\alpha\dot\theta mL\cos\alpha\cos\theta$", "dynamics"),
    ("(46)", r"$\ddot x_c mL\cos\alpha\sin\theta$, $\dot x_c\dot\theta mL\cos\alpha(\cos\theta + \sin\theta)$, "
             r"$-0.5\dot\theta mL^2\sin 2\alpha$, $-2\dot\theta c$",
     r"$\ddot x_c mL\cos\alpha\cos\theta$; no $\dot x_c\dot\theta$ term (it cancels); "
     r"$-0.5\dot\theta^2 mL^2\sin 2\alpha$; $-2\dot\alpha c$", "dynamics"),
    ("(47)", r"$0.5\ddot\theta Md^2 + 2K + I_{\hat x}\sin^2\alpha + \dots$ (no $mL^2\sin^2\alpha$), "
             r"$-\ddot x_c mL\sin\alpha\sin\alpha$, $\dot x_c\dot\alpha$ term",
     r"$\ddot\theta\,(\tfrac12 Md^2 + 2K + (I_{\hat x} + mL^2)\sin^2\alpha + I_{\hat z}\cos^2\alpha)$, "
     r"$-\ddot x_c mL\sin\alpha\sin\theta + \ddot y_c mL\sin\alpha\cos\theta$, "
     r"$+2\dot\alpha\dot\theta(I_{\hat x} + mL^2 - I_{\hat z})\sin\alpha\cos\alpha$ and no $\dot x_c\dot\alpha$ term",
     "dynamics"),
    ("(48)-(49)", r"$J\ddot\gamma_L = F_L - c(\dot\gamma_L - \dot\theta) - \lambda_1 r$",
     r"$J\ddot\gamma_L = \tau_L - c(\dot\gamma_L - \dot\alpha) - \lambda_1 r$ (friction acts on the "
     r"wheel's rate relative to the body, as in (38))", "dynamics"),
    ("(50)", r"$mL(\dot\theta^2 + \dot\alpha)\sin\alpha$; $F_d$ absent",
     r"$mL(\dot\theta^2 + \dot\alpha^2)\sin\alpha$; $+F_d$ in the numerator", "dynamics"),
    ("(51)", r"$-\ddot x mL\cos\alpha\,\dot\theta^2\cos\alpha\sin\alpha(I_{\hat z} - I_{\hat x} - mL^2)$ (operator missing)",
     r"$-\dot v mL\cos\alpha + \dot\theta^2\sin\alpha\cos\alpha(I_{\hat x} + mL^2 - I_{\hat z}) + F_d L\cos\alpha$",
     "typo"),
    ("(52)", r"$\phi/(2r)$ and $I_{\hat z} + 3K + \dots$",
     r"$d\,\phi/(2r) + \tau_d$ and $I_{\hat z} + 2K + \dots$: the yaw input lacks the track $d$ "
     r"(a factor 0.15 in the yaw authority) and the wheels' diametral inertia is counted 3 times "
     r"instead of 2", "dynamics"),
    ("(55)-(57)", r"keep $\dot\theta^2\alpha$, $\dot\alpha\alpha$, $\dot\theta\alpha$ and $\alpha^2$ terms",
     r"a linearization keeps none of them: about rest the yaw decouples, "
     r"$\ddot\theta = (d\phi/(2r) - c d^2\dot\theta/(2r^2) + \tau_d)/(I_{\hat z} + 2K + \tfrac{d^2}{2}(M + J/r^2))$, "
     r"and (55)-(56) are linear in $(\alpha, v, \dot\alpha)$; they also inherit (50)-(52)", "dynamics"),
)
