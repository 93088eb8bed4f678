def test_env_builds(env):
    r = env.client.get("/api/auth/me", headers=env.h("viewer"))
    assert r.status_code == 200 and r.json()["role"] == "viewer"
