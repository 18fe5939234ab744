# `uav-hier train --help`: a short page (the full composed config: `uav-hier train --cfg job`).
app_name: uav-hier train
header: "uav-hier train: train one method on one scenario, then evaluate it (Hydra app)."
footer: ""
template: |
  usage: uav-hier train [-m] [--cfg job] [--info] [group=option ...] [key=value ...]

  == Config groups (group=option; default first) ==
    scenario   default, sparse                  M, B, airspace 1000x1000x300 m, corridor, T_max
                                                (default: congested 40 m corridor; sparse: 200 m)
    physics    dyn, pybullet, gpd               simulator backend (dyn: numba rigid body)
    radio      itntn                            TBS/HAPS nodes, antennas, channel, quotas
    env        default, paper_literal           observations, reward (lambda, d_scale, alpha)
    method     ddqn, envelope, hier_llm,        what is trained (hier_llm = the paper's method;
               edge_only, haps_only,            edge_only/haps_only: ablations; random,
               random, hover_best_node,         hover_best_node, scripted, scripted_naive:
               scripted, scripted_naive         reference policies, evaluated only)
    learner    ddqn, envelope                   lr, gamma, buffer, epsilon (set by method)
    cognition  default                          T_LLM, T_HAPS, latencies, reflection trigger
    llm        rule, openai, replay             LLM backend (rule: offline stand-in, not an LLM)
    train      quick, smoke, paper              budget: smoke (tests), quick (default), paper
    +exp       m5..m30, tbs0..tbs8, fig3a..d    set M or B; fig3*: the paper's sweeps (with -m)

  == Useful overrides ==
    +exp=m20                                 M = 20 UAVs (Table I's M: m5, m10, ... m30)
    method=hier_llm                          the paper's hierarchical LLM + DDQN method
    scenario.num_uavs=10 scenario.num_tbs=2  M and B directly
    train=smoke | train=quick | train=paper  budget (train.total_uav_steps=N for any)
    seed=1                                   run seed (train.eval_seeds=[100,101]: eval seeds)
    llm=openai llm.edge.base_url=http://127.0.0.1:8000/v1   a real LLM server (README)
    physics=pybullet                         another physics backend
    train.torch_threads=2 train.device=cpu   compute
    -m method=ddqn,hier_llm seed=0,1,2       a sweep (joblib, one job per core / torch_threads)
    -m +exp=fig3d                            the paper's Fig. 3d sweep (54 jobs)
    resume=true run_dir=DIR                  continue an interrupted run in place

  == Outputs ==
    one run:  outputs/<date>/<time>_<method>_M<M>_B<B>_s<seed>/   (printed at start and end)
    a sweep:  multirun/<date>/<time>/<job>/   (fig3*: multirun/<fig>/...)
    in each:  episodes.csv, eval.csv, steps.csv, model.zip, eval_trajectory.npz, tb/ (docs/outputs.md)
    then:     uav-hier figures DIR      uav-hier render run_dir=DIR gif=true

  == More ==
    uav-hier train --cfg job [overrides]   the full composed config (every key)
    uav-hier train --hydra-help            Hydra's own flags
    uav-hier eval --help, uav-hier render --help, uav-hier --help
