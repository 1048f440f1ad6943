"""The paper's Table A1: average final return (± std over 10 runs) of the Oracle, SAC and
FANS-RL ("Ours"), by this project's task name."""

from __future__ import annotations

TABLE_A1: dict[str, tuple[str, dict[str, tuple[float, float]]]] = {
    "half_cheetah_wind_aep": ("Half-Cheetah: A-EP (D)",
                              {"oracle": (-24.4, 16.2), "sac": (-113.4, 28.5),
                               "fans": (-32.6, 25.0)}),
    "half_cheetah_joint_aep": ("Half-Cheetah: A-EP (A)",
                               {"oracle": (-9.6, 5.7), "sac": (-30.5, 12.1),
                                "fans": (-15.1, 9.8)}),
    "half_cheetah_wind_wep": ("Half-Cheetah: W-EP (D)",
                              {"oracle": (-48.2, 41.6), "sac": (-107.5, 20.6),
                               "fans": (-54.0, 23.0)}),
    "half_cheetah_wind_cont": ("Half-Cheetah: CONT (D)",
                               {"oracle": (-12.3, 27.7), "sac": (-112.0, 16.9),
                                "fans": (-24.8, 21.1)}),
    "half_cheetah_speed_aep": ("Half-Cheetah: A-EP (R)",
                               {"oracle": (-10.9, 20.1), "sac": (-131.5, 16.9),
                                "fans": (-38.7, 33.3)}),
    "half_cheetah_wind_speed_aep": ("Half-Cheetah: A-EP (R+D)",
                                    {"oracle": (-15.2, 38.1), "sac": (-105.3, 38.1),
                                     "fans": (-36.2, 26.0)}),
    "sawyer_reach": ("Sawyer-Reaching: A-EP (R)",
                     {"oracle": (6.4, 3.9), "sac": (-52.5, 9.1), "fans": (-9.7, 2.5)}),
    "minitaur_mass_cont": ("Minitaur: CONT (D)",
                           {"oracle": (31.3, 4.2), "sac": (-6.1, 3.9), "fans": (6.3, 10.4)}),
    "minitaur_mass_wep": ("Minitaur: W-EP (D)",
                          {"oracle": (44.9, 5.8), "sac": (-9.6, 5.5), "fans": (20.2, 11.9)}),
    "minitaur_mass_speed_aep": ("Minitaur: A-EP (R+D)",
                                {"oracle": (43.0, 4.7), "sac": (-8.7, 5.4),
                                 "fans": (40.2, 5.3)}),
}
"""task → (the paper's row label, {method: (mean, std)})."""
