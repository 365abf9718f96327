"""The page in a real browser: it shows the camera, drives the simulated robot by its joystick while
Space holds the dead man's switch, stops it when the switch is let go, and is refused without its token."""

import json
import urllib.error
import urllib.request

import pytest

from tests.runtime.web.conftest import serve
from tests.waiting import wait_until

TRIALS = 20


def test_the_page_drives_the_robot_only_while_the_dead_man_switch_is_held(tmp_path, chromium):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    served = serve(tmp_path, "--profile", "scooter", "--web", "0.0.0.0:0", "--duration", "40")
    try:
        # Without the token: 401 for the page, and for its WebSocket.
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(served.base, timeout=5)
        assert refused.value.code == 401
        with pytest.raises(urllib.error.HTTPError) as refused_ws:
            urllib.request.urlopen(served.base + "ws", timeout=5)
        assert refused_ws.value.code == 401

        chromium.get(served.url)
        frames = lambda: int(chromium.execute_script("return document.body.dataset.frames || 0"))  # noqa: E731
        view = lambda: chromium.execute_script("return document.getElementById('view').toDataURL()")  # noqa: E731
        speed = lambda: float(chromium.execute_script("return Number(document.body.dataset.measuredSpeed) || 0"))  # noqa: E731
        assert wait_until(lambda: frames() >= 5), "no camera frames on the page"
        chromium.find_element(By.ID, "arm").click()
        assert wait_until(lambda: "ARMED" in chromium.find_element(By.ID, "state").text)

        stick = chromium.find_element(By.ID, "stick")
        before = view()
        for trial in range(TRIALS):
            actions = ActionChains(chromium)
            actions.key_down(Keys.SPACE).click_and_hold(stick).move_by_offset(15 if trial % 2 else -15, -70)
            actions.perform()
            driving = wait_until(lambda: speed() > 0.2, timeout=3)  # the controller reports it moving
            ActionChains(chromium).key_up(Keys.SPACE).release().perform()
            assert driving, f"trial {trial}: the robot did not move while the switch was held"
            assert wait_until(lambda: speed() < 0.02, timeout=3), f"trial {trial}: no stop after the let-go"
        assert view() != before  # the camera image changed as the robot drove
        chromium.find_element(By.ID, "stop").click()
        assert wait_until(lambda: "STOPPED" in chromium.find_element(By.ID, "state").text)
    finally:
        served.process.terminate()
    served.finish()
    report = json.loads(served.report.read_text())
    hand = report["teleop"]
    # Each trial's let-go brought the robot to rest. A browser starved on a
    # loaded machine can fall silent mid-trial (a let-go of its own, after which the robot drives
    # on), so the let-goes are at least the trials; the timing is tests/runtime/teleop/test_operator.py's.
    assert hand["at_rest"] >= TRIALS and hand["let_gos"] >= TRIALS
    assert report["supervisor"]["stopped_because"] == "the operator stopped it"  # the page's STOP
    assert report["web"]["refused_requests"] == 2 and report["web"]["frames_sent"] > 0
    assert report["sim"]["collisions"] == 0 and report["sim"]["distance_m"] > 1.0
