"""Platform profiles: one TOML bundle per robot, validated into frozen dataclasses (standard library only)."""

from profiles.loader import ProfileError, available_profiles, load_profile, profile_path
from profiles.schema import Profile

__all__ = ["Profile", "ProfileError", "available_profiles", "load_profile", "profile_path"]
