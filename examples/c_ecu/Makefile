# The example brake ECU in C: the DBC's codec from cantools' generate_c_source (--use-round), SocketCAN.
#   make                     # build/ecu (generated sources in build/)
#   build/ecu --if vcan0     # then: hil conformance --bus socketcan:vcan0
PYTHON ?= python3
DBC ?= ../../dbc/brake_hil.dbc
BUILD ?= build
CFLAGS ?= -O2 -Wall -Wextra -std=c11

$(BUILD)/ecu: ecu.c $(BUILD)/brake_hil.c $(BUILD)/brake_hil.h $(BUILD)/e2e_ids.h
	$(CC) $(CFLAGS) -D_GNU_SOURCE -I$(BUILD) -o $@ ecu.c $(BUILD)/brake_hil.c -lm

$(BUILD)/brake_hil.c $(BUILD)/brake_hil.h: $(DBC)
	mkdir -p $(BUILD)
	$(PYTHON) -m cantools generate_c_source --use-round --node EBCM --database-name brake_hil -o $(BUILD) $(DBC)

# the E2E_DataID of every message (a DBC attribute, which generate_c_source does not emit)
$(BUILD)/e2e_ids.h: $(DBC)
	mkdir -p $(BUILD)
	$(PYTHON) -c "import cantools, sys; db = cantools.database.load_file(sys.argv[1]); \
	print('\n'.join(f'#define E2E_ID_{m.frame_id:03X} ({int(m.dbc.attributes[\"E2E_DataID\"].value)}u)' \
	for m in db.messages if m.dbc and 'E2E_DataID' in m.dbc.attributes))" $(DBC) > $@

clean:
	rm -rf $(BUILD)
.PHONY: clean
