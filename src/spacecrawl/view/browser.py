"""A headless Chromium that opens the viewer's page and takes screenshots (Selenium, the
distribution's chromium and chromedriver): `spacecrawl view --screenshot` and the browser tests.

WebGL runs on the CPU (SwiftShader), so this works on servers without a display or GPU.
"""

from __future__ import annotations

import io
import os
import shutil
import time
from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
DRIVERS = ("chromedriver",)
CHROMIUM_ARGS = ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--hide-scrollbars")
SETTLE_S = 20.0  # at most, until two screenshots in a row are equal (the scene has been drawn)


def find_chromium() -> tuple[str, str] | None:
    """(browser, driver) executables, or None where either is missing."""
    browser = os.environ.get("SPACECRAWL_CHROMIUM") or next(filter(None, map(shutil.which, BROWSERS)), None)
    driver = os.environ.get("SPACECRAWL_CHROMEDRIVER") or next(filter(None, map(shutil.which, DRIVERS)), None)
    return (browser, driver) if browser and driver else None


def chromium_problem() -> str | None:
    """Why no headless browser can run here (None when one can)."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install 'spacecrawl[view]')"
    if find_chromium() is None:
        return "no chromium and chromedriver on PATH (Debian: apt-get install chromium chromium-driver)"
    return None


class Browser:
    """One headless Chromium window of width x height pixels."""

    def __init__(self, width: int = 1200, height: int = 720) -> None:
        why = chromium_problem()
        if why is not None:
            raise SpacecrawlError(f"no headless browser: {why}")
        from selenium import webdriver
        from selenium.common.exceptions import WebDriverException
        from selenium.webdriver.chrome.service import Service

        browser, driver = find_chromium()
        opts = webdriver.ChromeOptions()
        for a in (*CHROMIUM_ARGS, f"--window-size={width},{height}"):
            opts.add_argument(a)
        opts.binary_location = browser
        try:
            self.driver = webdriver.Chrome(service=Service(driver), options=opts)
        except WebDriverException as e:
            raise SpacecrawlError(f"chromium did not start ({str(e.msg or e).splitlines()[0]})") from None

    def open(self, url: str) -> None:
        self.driver.get(url)

    def dismiss_notices(self) -> None:
        """Close the page's notices (the viewer warns that WebGL runs in software here)."""
        self.driver.execute_script(
            "document.querySelectorAll('[class*=\"Notification-closeButton\"]').forEach(b => b.click());")

    def screenshot(self) -> np.ndarray:
        """(H, W, 3) uint8: the page as drawn now."""
        import imageio.v3 as iio

        return np.asarray(iio.imread(io.BytesIO(self.driver.get_screenshot_as_png())))[..., :3]

    def settled(self, timeout: float = SETTLE_S, interval: float = 1.0) -> np.ndarray:
        """A screenshot once the page stops changing (two equal in a row), or the last at timeout."""
        last = self.screenshot()
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            time.sleep(interval)
            img = self.screenshot()
            if np.array_equal(img, last):
                return img
            last = img
        return last

    def close(self) -> None:
        self.driver.quit()

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def save_png(img: np.ndarray, path: str | Path) -> Path:
    import imageio.v3 as iio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, img)
    return path
