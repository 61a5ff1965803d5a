"""Published numbers (reference.md, "Table values"): {table: {method: {measure: (e_x, e_y, e_z)}}}."""

TABLES = {
    "table2": {  # circle, simulation
        "MNPD": {"rms": (8.6035e-4, 2.5297e-3, 6.7063e-3), "mad": (1.3391e-4, 5.5760e-4, 1.3227e-3)},
        "SNA-PID": {"rms": (8.1755e-4, 9.0910e-3, 9.9509e-3), "mad": (1.8123e-4, 8.0183e-3, 8.0622e-3)},
        "PID": {"rms": (1.0547e-3, 1.2872e-2, 1.3803e-2), "mad": (2.1417e-4, 1.1419e-2, 1.1686e-2)},
        "SNPD": {"rms": (7.8284e-4, 2.1269e-3, 3.5693e-3), "mad": (1.2753e-4, 6.0505e-4, 6.4863e-4)},
    },
    "table3": {  # rose, simulation
        "MNPD": {"rms": (6.9811e-4, 2.1346e-3, 4.4524e-3), "mad": (8.7982e-5, 3.6619e-4, 4.9729e-4)},
        "SNA-PID": {"rms": (8.1755e-4, 7.9247e-3, 9.0976e-3), "mad": (1.8123e-4, 6.8568e-3, 7.1826e-3)},
        "PID": {"rms": (1.0547e-3, 1.1191e-2, 1.2804e-2), "mad": (2.1404e-4, 9.1301e-3, 9.9235e-3)},
        "SNPD": {"rms": (7.7519e-4, 2.1415e-3, 3.5652e-3), "mad": (1.2586e-4, 5.8940e-4, 6.4607e-4)},
    },
    "table4": {  # rose, real robot
        "SNPD": {"rms": (3.7452e-3, 3.3248e-3, 8.4861e-3), "mad": (9.5960e-4, 1.1829e-3, 2.0750e-3)},
        "PID": {"rms": (2.9319e-3, 1.7032e-2, 2.1101e-2), "mad": (1.3942e-3, 1.2963e-2, 1.6109e-2)},
    },
    "table5": {  # trapezoid, real robot
        "SNPD": {"rms": (3.8064e-3, 3.4122e-3, 8.1596e-3), "mad": (8.8564e-4, 1.3090e-3, 2.0708e-3)},
        "PID": {"rms": (3.0025e-3, 5.5684e-2, 1.8825e-2), "mad": (1.7514e-3, 3.5206e-2, 1.5032e-2)},
    },
    "table6": {  # sinusoid, real robot, SNPD under three conditions
        "Test 1": {"rms": (7.7389e-3, 5.0422e-3, 1.2476e-2), "mad": (2.4092e-3, 1.9660e-3, 4.1409e-3)},
        "Test 2": {"rms": (8.2315e-3, 7.2873e-3, 1.2537e-2), "mad": (2.9295e-3, 2.5150e-3, 4.1397e-3)},
        "Test 3": {"rms": (8.2503e-3, 6.8967e-3, 1.2678e-2), "mad": (2.8684e-3, 4.1865e-3, 4.1863e-3)},
    },
}


def printed(v: float) -> str:
    """A number as the paper prints it: five significant digits."""
    return f"{v:.4e}"
