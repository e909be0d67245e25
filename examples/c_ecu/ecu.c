/* An example brake ECU in C on SocketCAN, built on the codec cantools generates from the DBC.
 *
 * The same contract as examples/external_ecu/minimal_ecu.py (and as the rig's own ECU): it reads
 * the six sensor messages, checks their AUTOSAR E2E Profile 2 protection (CRC8H2F over bytes 1..7
 * and the E2E_DataID; a repeated alive counter is no new frame) and their age (stale after 3 of
 * their cycles); every 2 ms it sends EBCM_MotorTorqueReq and EBCM_FrictionBrakeReq, every 20 ms
 * EBCM_Status (Mode, FaultFlags), each with counter and CRC. A simple slip controller: the brake
 * pedal asks a net axle torque (front 3500, rear 2500 N*m at full pedal), cut back when the axle's
 * slip passes 0.15, regenerative first (up to 400 N*m at the motor, above 2.5 rad/s), friction for
 * the rest; SAFE_STATE (no regen, pedal friction) while an input is stale or its CRC bad.
 *
 *   build/ecu --if vcan0 [--time-scale K]     (K < 1: every cycle stretched by 1/K, for slow machines)
 */
#include <errno.h>
#include <math.h>
#include <net/if.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <linux/can.h>
#include <linux/can/raw.h>

#include "brake_hil.h"
#include "e2e_ids.h"

#define WHEEL_RADIUS_M 0.37
#define GEAR 11.0
#define MOTOR_LIMIT_NM 400.0
#define SLIP_LIMIT 0.15
#define REGEN_MIN_SPEED_RADPS 2.5
#define TIMEOUT_CYCLES 3.0

static volatile sig_atomic_t stopping = 0;
static void on_signal(int sig) { (void)sig; stopping = 1; }

static uint8_t crc_table[256];
static void crc_init(void) {
    for (int byte = 0; byte < 256; byte++) {
        uint8_t crc = (uint8_t)byte;
        for (int bit = 0; bit < 8; bit++)
            crc = (crc & 0x80) ? (uint8_t)((crc << 1) ^ 0x2F) : (uint8_t)(crc << 1);
        crc_table[byte] = crc;
    }
}
static uint8_t profile2_crc(const uint8_t *data, size_t length, uint8_t data_id) {
    uint8_t crc = 0xFF;
    for (size_t i = 1; i < length; i++) crc = crc_table[crc ^ data[i]];
    return (uint8_t)(crc_table[crc ^ data_id] ^ 0xFF);
}

struct input {
    uint32_t id;
    uint8_t data_id;
    double cycle_s;
    int seen;
    int counter;
    double received_s;
    uint8_t data[8];
};

static struct input inputs[] = {
    {BRAKE_HIL_WSS_WHEEL_SPEEDS_FRAME_ID, E2E_ID_0C0, BRAKE_HIL_WSS_WHEEL_SPEEDS_CYCLE_TIME_MS / 1000.0, 0, -1, 0, {0}},
    {BRAKE_HIL_REF_VEHICLE_MOTION_FRAME_ID, E2E_ID_0C1, BRAKE_HIL_REF_VEHICLE_MOTION_CYCLE_TIME_MS / 1000.0, 0, -1, 0, {0}},
    {BRAKE_HIL_DRV_PEDALS_FRAME_ID, E2E_ID_120, BRAKE_HIL_DRV_PEDALS_CYCLE_TIME_MS / 1000.0, 0, -1, 0, {0}},
    {BRAKE_HIL_MCU_MOTOR_SPEEDS_FRAME_ID, E2E_ID_140, BRAKE_HIL_MCU_MOTOR_SPEEDS_CYCLE_TIME_MS / 1000.0, 0, -1, 0, {0}},
    {BRAKE_HIL_BMS_PACK_STATUS_FRAME_ID, E2E_ID_150, BRAKE_HIL_BMS_PACK_STATUS_CYCLE_TIME_MS / 1000.0, 0, -1, 0, {0}},
    {BRAKE_HIL_BMS_LIMITS_FRAME_ID, E2E_ID_151, BRAKE_HIL_BMS_LIMITS_CYCLE_TIME_MS / 1000.0, 0, -1, 0, {0}},
};
#define N_INPUTS (sizeof(inputs) / sizeof(inputs[0]))
enum { WSS, REF, DRV, MCU };

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double clamp(double value, double low, double high) { return value < low ? low : (value > high ? high : value); }

static void send_frame(int sock, uint32_t id, uint8_t *data, int length, uint8_t data_id) {
    struct can_frame frame;
    memset(&frame, 0, sizeof frame);
    data[0] = profile2_crc(data, (size_t)length, data_id);
    frame.can_id = id;
    frame.can_dlc = (uint8_t)length;
    memcpy(frame.data, data, (size_t)length);
    if (write(sock, &frame, sizeof frame) != (ssize_t)sizeof frame && errno != ENOBUFS)
        perror("ecu: write");
}

int main(int argc, char **argv) {
    const char *interface = "vcan0";
    double time_scale = 1.0;
    for (int i = 1; i + 1 < argc; i += 2) {
        if (!strcmp(argv[i], "--if")) interface = argv[i + 1];
        else if (!strcmp(argv[i], "--time-scale")) time_scale = atof(argv[i + 1]);
        else { fprintf(stderr, "usage: %s [--if vcan0] [--time-scale K]\n", argv[0]); return 2; }
    }
    if (!(time_scale > 0)) { fprintf(stderr, "ecu: --time-scale must be positive\n"); return 2; }
    crc_init();
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);

    int sock = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (sock < 0) { perror("ecu: socket"); return 1; }
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    strncpy(ifr.ifr_name, interface, IFNAMSIZ - 1);
    if (ioctl(sock, SIOCGIFINDEX, &ifr) < 0) { perror("ecu: no such interface"); return 1; }
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(sock, (struct sockaddr *)&addr, sizeof addr) < 0) { perror("ecu: bind"); return 1; }

    const double period_s = BRAKE_HIL_EBCM_MOTOR_TORQUE_REQ_CYCLE_TIME_MS / 1000.0 / time_scale;
    const long status_every = BRAKE_HIL_EBCM_STATUS_CYCLE_TIME_MS / BRAKE_HIL_EBCM_MOTOR_TORQUE_REQ_CYCLE_TIME_MS;
    uint8_t counter_torque = 0, counter_friction = 0, counter_status = 0;
    int crc_errors = 0;
    struct timespec deadline;
    clock_gettime(CLOCK_MONOTONIC, &deadline);
    fprintf(stderr, "ecu: on %s, period %.3f ms of wall time\n", interface, period_s * 1e3);

    for (long tick = 0; !stopping; tick++) {
        struct can_frame frame;
        while (recv(sock, &frame, sizeof frame, MSG_DONTWAIT) == (ssize_t)sizeof frame) {
            for (size_t i = 0; i < N_INPUTS; i++) {
                struct input *in = &inputs[i];
                if ((frame.can_id & CAN_EFF_MASK) != in->id) continue;
                if (frame.can_dlc != 8 || profile2_crc(frame.data, 8, in->data_id) != frame.data[0]) {
                    crc_errors++;
                    break;
                }
                int counter = frame.data[1] & 0x0F;
                if (counter == in->counter) break;   /* repeated: no new frame */
                in->counter = counter;
                in->seen = 1;
                in->received_s = now_s();
                memcpy(in->data, frame.data, 8);
                break;
            }
        }
        double now = now_s();
        int stale = 0;
        for (size_t i = 0; i < N_INPUTS; i++)
            if (!inputs[i].seen || now - inputs[i].received_s > TIMEOUT_CYCLES * inputs[i].cycle_s / time_scale)
                stale = 1;

        struct brake_hil_wss_wheel_speeds_t wss;
        struct brake_hil_ref_vehicle_motion_t ref;
        struct brake_hil_drv_pedals_t drv;
        struct brake_hil_mcu_motor_speeds_t mcu;
        brake_hil_wss_wheel_speeds_unpack(&wss, inputs[WSS].data, 8);
        brake_hil_ref_vehicle_motion_unpack(&ref, inputs[REF].data, 8);
        brake_hil_drv_pedals_unpack(&drv, inputs[DRV].data, 8);
        brake_hil_mcu_motor_speeds_unpack(&mcu, inputs[MCU].data, 8);
        double pedal = inputs[DRV].seen ? brake_hil_drv_pedals_brake_pedal_decode(drv.brake_pedal) : 0.0;
        double speed = brake_hil_ref_vehicle_motion_vehicle_speed_decode(ref.vehicle_speed);
        double omega[2] = {brake_hil_wss_wheel_speeds_wheel_speed_front_decode(wss.wheel_speed_front),
                           brake_hil_wss_wheel_speeds_wheel_speed_rear_decode(wss.wheel_speed_rear)};
        double motor_speed[2] = {brake_hil_mcu_motor_speeds_motor_speed_front_decode(mcu.motor_speed_front),
                                 brake_hil_mcu_motor_speeds_motor_speed_rear_decode(mcu.motor_speed_rear)};
        const double pedal_torque[2] = {3500.0, 2500.0};
        double motor[2] = {0.0, 0.0}, brake[2] = {0.0, 0.0};
        uint8_t mode = BRAKE_HIL_EBCM_STATUS_MODE_STANDBY_CHOICE;
        if (stale) {
            mode = BRAKE_HIL_EBCM_STATUS_MODE_SAFE_STATE_CHOICE;
            for (int axle = 0; axle < 2; axle++) brake[axle] = pedal * pedal_torque[axle];
        } else if (pedal > 0.0) {
            mode = BRAKE_HIL_EBCM_STATUS_MODE_SMC_BRAKING_CHOICE;
            for (int axle = 0; axle < 2; axle++) {
                double slip = (omega[axle] * WHEEL_RADIUS_M - speed) / fmax(speed, 0.5);
                double demand = pedal * pedal_torque[axle];
                if (-slip > SLIP_LIMIT) demand *= fmax(0.0, 1.0 - 5.0 * (-slip - SLIP_LIMIT));
                double regen = motor_speed[axle] > REGEN_MIN_SPEED_RADPS ? fmin(demand / GEAR, MOTOR_LIMIT_NM) : 0.0;
                motor[axle] = -regen;
                brake[axle] = demand - regen * GEAR;
            }
        }

        uint8_t data[8];
        struct brake_hil_ebcm_motor_torque_req_t torque;
        brake_hil_ebcm_motor_torque_req_init(&torque);
        torque.ebcm_motor_torque_req_counter = counter_torque;
        counter_torque = (uint8_t)((counter_torque + 1) & 0x0F);
        torque.motor_torque_req_front = brake_hil_ebcm_motor_torque_req_motor_torque_req_front_encode(clamp(motor[0], -500, 500));
        torque.motor_torque_req_rear = brake_hil_ebcm_motor_torque_req_motor_torque_req_rear_encode(clamp(motor[1], -500, 500));
        brake_hil_ebcm_motor_torque_req_pack(data, &torque, sizeof data);
        send_frame(sock, BRAKE_HIL_EBCM_MOTOR_TORQUE_REQ_FRAME_ID, data, 8, E2E_ID_0A0);

        struct brake_hil_ebcm_friction_brake_req_t friction;
        brake_hil_ebcm_friction_brake_req_init(&friction);
        friction.ebcm_friction_brake_req_counter = counter_friction;
        counter_friction = (uint8_t)((counter_friction + 1) & 0x0F);
        friction.friction_torque_req_front = brake_hil_ebcm_friction_brake_req_friction_torque_req_front_encode(clamp(brake[0], 0, 16383.75));
        friction.friction_torque_req_rear = brake_hil_ebcm_friction_brake_req_friction_torque_req_rear_encode(clamp(brake[1], 0, 16383.75));
        brake_hil_ebcm_friction_brake_req_pack(data, &friction, sizeof data);
        send_frame(sock, BRAKE_HIL_EBCM_FRICTION_BRAKE_REQ_FRAME_ID, data, 8, E2E_ID_0A1);

        if (tick % status_every == 0) {
            struct brake_hil_ebcm_status_t status;
            brake_hil_ebcm_status_init(&status);
            status.ebcm_status_counter = counter_status;
            counter_status = (uint8_t)((counter_status + 1) & 0x0F);
            status.mode = mode;
            status.fault_flags = (uint16_t)((stale ? BRAKE_HIL_EBCM_STATUS_FAULT_FLAGS_INPUT_STALE_CHOICE : 0)
                                            | (crc_errors ? BRAKE_HIL_EBCM_STATUS_FAULT_FLAGS_CRC_ERROR_CHOICE : 0));
            crc_errors = 0;
            brake_hil_ebcm_status_pack(data, &status, sizeof data);
            send_frame(sock, BRAKE_HIL_EBCM_STATUS_FRAME_ID, data, 8, E2E_ID_200);
        }

        /* absolute deadlines; a tick more than one period late skips instead of bunching */
        long step_ns = (long)(period_s * 1e9);
        deadline.tv_nsec += step_ns;
        while (deadline.tv_nsec >= 1000000000L) { deadline.tv_nsec -= 1000000000L; deadline.tv_sec++; }
        struct timespec current;
        clock_gettime(CLOCK_MONOTONIC, &current);
        double late = (double)(current.tv_sec - deadline.tv_sec) + 1e-9 * (double)(current.tv_nsec - deadline.tv_nsec);
        if (late > period_s) deadline = current;
        else clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, NULL);
    }
    close(sock);
    fprintf(stderr, "ecu: stopped\n");
    return 0;
}
