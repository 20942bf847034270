// The RTL soft-core's SoC for `ykgen size --target vexriscv-imac` (docs/sizing.md, "Cycles on
// the RTL"): VexRiscv (LiteX's IMAC configuration, Verilog from pythondata-cpu-vexriscv)
// simulated by Verilator, with
//   - instruction memory at 0x00000000 and data memory at 0x40000000 (both cached by the core),
//     single-cycle Wishbone SRAM: ACK in the cycle after the request;
//   - the converters at 0xF0000000 (uncached, as every address with bit 31 set): ADC data
//     (IEEE-754 single volts) at +0, DAC data at +4; reading the ADC waits for the sampling
//     timer, which raises the core's timer interrupt line as well;
//   - a sample marker at +8: the firmware writes 1 before it reads the ADC and 2 after it wrote
//     the DAC, so the cycles between are the sample's work.
// Usage: rtl_tb IMAGE YS OUT PERIOD_CYCLES. IMAGE: the memory image (IMEM then DMEM, raw);
// YS: the measurements (float32, one a sample); OUT: one line a sample, "cycles dac_bits".
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>

#include "VVexRiscv.h"
#include "verilated.h"

static const uint32_t IMEM_BASE = 0x00000000u, IMEM_SIZE = 64u * 1024u;
static const uint32_t DMEM_BASE = 0x40000000u, DMEM_SIZE = 64u * 1024u;
static const uint32_t IO_BASE = 0xF0000000u;

struct Bus {
    bool ack = false;
    uint32_t data = 0;
};

static std::vector<uint8_t> imem(IMEM_SIZE), dmem(DMEM_SIZE);

static uint8_t *mem_at(uint32_t addr)
{
    if (addr - IMEM_BASE < IMEM_SIZE) return &imem[addr - IMEM_BASE];
    if (addr - DMEM_BASE < DMEM_SIZE) return &dmem[addr - DMEM_BASE];
    return nullptr;
}

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: rtl_tb IMAGE YS OUT PERIOD_CYCLES\n");
        return 2;
    }
    FILE *f = fopen(argv[1], "rb");
    if (!f || fread(imem.data(), 1, IMEM_SIZE, f) != IMEM_SIZE || fread(dmem.data(), 1, DMEM_SIZE, f) != DMEM_SIZE) {
        fprintf(stderr, "rtl_tb: cannot read the image %s\n", argv[1]);
        return 2;
    }
    fclose(f);
    std::vector<float> ys;
    f = fopen(argv[2], "rb");
    float v;
    while (f && fread(&v, sizeof v, 1, f) == 1) ys.push_back(v);
    if (f) fclose(f);
    FILE *out = fopen(argv[3], "w");
    const uint64_t period = strtoull(argv[4], nullptr, 10);
    if (!out || ys.empty() || period == 0) {
        fprintf(stderr, "rtl_tb: bad arguments\n");
        return 2;
    }

    Verilated::commandArgs(argc, argv);
    VVexRiscv *cpu = new VVexRiscv;
    cpu->externalResetVector = IMEM_BASE;
    cpu->timerInterrupt = 0;
    cpu->softwareInterrupt = 0;
    cpu->externalInterruptArray = 0;
    cpu->reset = 1;
    for (int i = 0; i < 8; ++i) {
        cpu->clk = 0; cpu->eval(); cpu->clk = 1; cpu->eval();
    }
    cpu->reset = 0;

    Bus ib, db;
    uint64_t cycle = 0, start = 0, next_sample = period;
    size_t k = 0;
    uint32_t dac = 0;
    const uint64_t limit = (uint64_t)(ys.size() + 2) * period * 4 + 100000000ull;
    int rc = 0;
    while (k < ys.size()) {
        cpu->clk = 0;
        cpu->eval();
        // drive the slaves' responses for this cycle (registered: the request seen last cycle)
        cpu->iBusWishbone_ACK = ib.ack;
        cpu->iBusWishbone_DAT_MISO = ib.data;
        cpu->iBusWishbone_ERR = 0;
        cpu->dBusWishbone_ACK = db.ack;
        cpu->dBusWishbone_DAT_MISO = db.data;
        cpu->dBusWishbone_ERR = 0;
        cpu->timerInterrupt = cycle >= next_sample;
        cpu->clk = 1;
        cpu->eval();
        ++cycle;
        // instruction bus
        if (cpu->iBusWishbone_CYC && cpu->iBusWishbone_STB && !ib.ack) {
            uint32_t a = (uint32_t)cpu->iBusWishbone_ADR << 2;
            uint8_t *p = mem_at(a);
            if (!p) { fprintf(stderr, "rtl_tb: instruction fetch at 0x%08x\n", a); rc = 3; break; }
            memcpy(&ib.data, p, 4);
            ib.ack = true;
        } else {
            ib.ack = false;
        }
        // data bus
        if (cpu->dBusWishbone_CYC && cpu->dBusWishbone_STB && !db.ack) {
            uint32_t a = (uint32_t)cpu->dBusWishbone_ADR << 2;
            bool we = cpu->dBusWishbone_WE;
            uint32_t w = cpu->dBusWishbone_DAT_MOSI, sel = cpu->dBusWishbone_SEL;
            if (a >= IO_BASE) {
                uint32_t off = a - IO_BASE;
                if (off == 0 && !we) {
                    if (cycle < next_sample) {
                        continue;   // the ADC read waits for the sampling instant: no ACK yet
                    }
                    memcpy(&db.data, &ys[k], 4);
                    next_sample += period;
                } else if (off == 4 && we) {
                    dac = w;
                } else if (off == 8 && we) {
                    if (w == 1) {
                        start = cycle;
                    } else if (w == 2) {
                        fprintf(out, "%llu %u\n", (unsigned long long)(cycle - start), dac);
                        ++k;
                    }
                } else {
                    fprintf(stderr, "rtl_tb: IO access at 0x%08x\n", a); rc = 3; break;
                }
            } else {
                uint8_t *p = mem_at(a);
                if (!p) { fprintf(stderr, "rtl_tb: data access at 0x%08x\n", a); rc = 3; break; }
                if (we) {
                    for (int b = 0; b < 4; ++b) if (sel & (1u << b)) p[b] = (uint8_t)(w >> (8 * b));
                } else {
                    memcpy(&db.data, p, 4);
                }
            }
            db.ack = true;
        } else {
            db.ack = false;
        }
        if (cycle > limit) { fprintf(stderr, "rtl_tb: no progress after %llu cycles\n", (unsigned long long)cycle); rc = 4; break; }
    }
    fclose(out);
    cpu->final();
    delete cpu;
    return rc;
}
