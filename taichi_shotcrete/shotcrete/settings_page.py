"""``python3 -m taichi_shotcrete.shotcrete.settings_page > docs/settings.md``: the settings page."""

from .settings import settings_markdown

if __name__ == "__main__":
    print(settings_markdown(), end="")
