"""Why sampo's NARX feature names look like `y(k-1)` and not `y[k-1]`.

LightGBM rejects feature names with JSON special characters (`[ ] { } " , :`), so names with
brackets cannot be LightGBM `feature_names`; parentheses, `+` and `-` are accepted, survive a
model file round trip, and are what `sampo_core::learned::Signal::feature_name` generates.

Run: python3 scripts/check_narx_feature_names.py (needs lightgbm and numpy; never used by CI).
"""

import lightgbm as lgb
import numpy as np

rng = np.random.default_rng(0)
x = rng.random((200, 3))
y = x[:, 0] + x[:, 1]

for names, accepted in (
    (["y[k]", "u[k]", "e0[k+1]"], False),
    (["y(k)", "u(k-1)", "e0(k+1)"], True),
):
    try:
        booster = lgb.train(
            {"verbose": -1, "num_leaves": 4},
            lgb.Dataset(x, y, feature_name=names),
            num_boost_round=2,
        )
        reloaded = lgb.Booster(model_str=booster.model_to_string())
        ok = reloaded.feature_name() == names
    except lgb.basic.LightGBMError:
        ok = False
    status = "accepted" if ok else "rejected"
    assert ok == accepted, f"{names}: expected {'accepted' if accepted else 'rejected'}"
    print(f"{' '.join(names)}: {status} by LightGBM {lgb.__version__}")
