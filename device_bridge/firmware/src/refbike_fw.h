// RefBike firmware reference library: frame codec, table store with atomic swap, gain
// interpolation. Static memory only (no new/malloc), no exceptions, no RTTI. See ../README.md.
#pragma once
#include "refbike_fw/cobs.h"
#include "refbike_fw/crc32.h"
#include "refbike_fw/frame.h"
#include "refbike_fw/gain_interp.h"
#include "refbike_fw/protocol.h"
#include "refbike_fw/table_store.h"
