"""Experiment (not part of the package): DAgger with a *discrete* student, for agents/README.md.

    python benchmarks/experiments/dagger_discrete.py past 8 60     # obs, rounds, episodes/round
    python benchmarks/experiments/dagger_discrete.py oracle 8 60
    python benchmarks/experiments/dagger_discrete.py crowdmac 8 60   # any forecaster name

The student classifies over the 73 first velocities of ``forecast_mpc_oracle``'s candidate plans
(24 headings relative to the goal x 3 speeds + stop), trained by cross-entropy on the teacher's
choice, instead of regressing the action by MSE (agents/imitation.py). Why: the teacher's choice
is multimodal (pass left or right of a person) and an MSE mean falls between the modes. Same
DAgger schedule (student share 1 - 0.5**r), same crops, validation seeds 0-99 at miss 0.3. It reads
the planner's candidate table (private attributes), so it is a throwaway, not an API.
"""
import sys, numpy as np, torch, torch.nn as nn, torch.nn.functional as F
torch.set_num_threads(1)
from agents.planners import make_planner
from agents.observation import ObsConfig, adapt_single
from agents.imitation import _teacher_obs
from crowdnav_env import CrowdNavEnv
from agents.evaluate import evaluate

mode = sys.argv[1]  # past | oracle | crowdmac | constant_velocity | ... (a forecaster name)
cfg = ObsConfig(mode="past") if mode == "past" else ObsConfig(mode="forecast")
env = CrowdNavEnv(miss_rate=0.3, forecaster=None if mode == "past" else mode)
teacher = make_planner("forecast_mpc_oracle")
# discrete actions: unique (heading offset, speed) pairs of the MPC's candidates
pairs = sorted(set(zip(np.round(teacher._ang, 6), np.round(teacher._speed, 6))))
ang = np.array([p[0] for p in pairs]); spd = np.array([p[1] for p in pairs]); K = len(pairs)
lookup = {p: i for i, p in enumerate(pairs)}
def teacher_label(obs):
    cost, v1 = teacher.costs(_teacher_obs(env, obs)); b = int(np.argmin(cost))
    teacher.predict(_teacher_obs(env, obs))  # keeps its smoothness state
    return lookup[(round(float(teacher._ang[b]), 6), round(float(teacher._speed[b]), 6))]
def to_action(idx, obs):
    g = obs["robot"][:2]; base = np.arctan2(g[1], g[0]); a = base + ang[idx]
    act = spd[idx] * np.array([np.cos(a), np.sin(a)]); d = np.hypot(*g)
    if ang[idx] == 0 and d < 0.4: act = act * d / 0.4
    return act.astype(np.float32)
C = cfg.n_channels
class Net(nn.Module):
    def __init__(s):
        super().__init__()
        s.conv = nn.Sequential(nn.Conv2d(C, 16, 3, 2, 1), nn.ReLU(), nn.Conv2d(16, 32, 3, 2, 1), nn.ReLU(),
                               nn.Conv2d(32, 32, 3, 1, 1), nn.ReLU(), nn.Flatten(), nn.Linear(32 * 64, 128), nn.ReLU())
        s.st = nn.Sequential(nn.Linear(7, 64), nn.ReLU()); s.head = nn.Sequential(nn.Linear(192, 128), nn.ReLU(), nn.Linear(128, K))
    def forward(s, m, r): return s.head(torch.cat([s.conv(m), s.st(r)], 1))
torch.manual_seed(0); net = Net(); opt = torch.optim.Adam(net.parameters(), 1e-3)
class Agent:
    name = "cls"; forecaster = None if mode == "past" else mode
    def reset(self): pass
    def predict(self, obs):
        o = adapt_single(obs, cfg)
        with torch.no_grad(): idx = int(net(torch.as_tensor(o["maps"])[None], torch.as_tensor(o["robot"])[None]).argmax())
        return to_action(idx, obs)
agent = Agent(); rng = np.random.default_rng(0)
M, R, Y = [], [], []
seed = 502000
for rnd in range(int(sys.argv[2])):
    p_student = 0.0 if rnd == 0 else 1 - 0.5 ** rnd
    out = {"s": 0, "c": 0, "t": 0}
    for ep in range(int(sys.argv[3])):
        obs, _ = env.reset(seed=seed); seed += 1; teacher.reset()
        while True:
            o = adapt_single(obs, cfg); y = teacher_label(obs)
            M.append(o["maps"]); R.append(o["robot"]); Y.append(y)
            a = agent.predict(obs) if rng.random() < p_student else to_action(y, obs)
            obs, r, te, tr, info = env.step(a)
            if te or tr: break
        out["s" if info["is_success"] else "c" if info["collision"] else "t"] += 1
    m_t, r_t, y_t = torch.as_tensor(np.stack(M)), torch.as_tensor(np.stack(R)), torch.as_tensor(Y)
    for _ in range(8):
        perm = torch.randperm(len(Y))
        for i in range(0, len(Y), 256):
            j = perm[i:i + 256]; loss = F.cross_entropy(net(m_t[j], r_t[j]), y_t[j])
            opt.zero_grad(); loss.backward(); opt.step()
    print(f"round {rnd} p_student {p_student:.2f} samples {len(Y)} loss {float(loss.detach()):.3f} executed {out}", flush=True)
r = evaluate(agent, 100, 0.3, seeds=range(100), progress=False, forecaster=agent.forecaster)
print("VAL miss 0.3:", {k: r[k] for k in ("success_rate", "collision_rate", "timeout_rate")}, flush=True)
