"""The built add-on zip (build/snow_buildup-*.zip) enables from its own folder and uses its bundled engine."""

import glob
import os
import shutil
import sys
import zipfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402
import test_addon_bundle as bundle  # noqa: E402  (its import leaves the checkout's engine off sys.path)


def _zip_path():
    """SNOW_BUILDUP_ZIP, else the newest build/snow_buildup-*.zip if it is newer than the add-on sources."""
    if os.environ.get("SNOW_BUILDUP_ZIP"):
        return os.environ["SNOW_BUILDUP_ZIP"]
    zips = sorted(glob.glob(os.path.join(_support.REPO, "build", "snow_buildup-*.zip")), key=os.path.getmtime)
    return zips[-1] if zips and os.path.getmtime(zips[-1]) >= bundle._newest_source_mtime() else None


def test_built_zip():
    path = _zip_path()
    if path is None:
        print("     skipped: no build/snow_buildup-*.zip newer than the add-on sources (build target addon_zip)")
        return
    scripts = os.path.join(bundle.STAGE, "zip")
    with zipfile.ZipFile(path) as archive:  # what Preferences > Add-ons > Install does with it
        archive.extractall(os.path.join(scripts, "addons"))
    print(f"     {path}")
    bundle._enable_and_convert(scripts)


try:
    _support.run(test_built_zip)
finally:
    shutil.rmtree(bundle.STAGE, ignore_errors=True)
