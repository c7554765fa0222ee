//! URDF import (being written).
