// Runs one JSS kernel-language program once and dumps every register as raw bytes.
// usage: jss_dump CONFIG.json PROGRAM.txt OUT_DIR
// OUT_DIR/manifest.txt: one line per register "NAME KIND ROWS COLS" (KIND a: int16, d: uint8).
#include <simulator/external/parser.h>

#include <fstream>
#include <iostream>
#include <string>

#include "scamp5/scamp5.h"

static void dump(const std::string& dir, const std::string& name, char kind, cv::Mat m, std::ofstream& manifest) {
    cv::Mat c = m.isContinuous() ? m : m.clone();
    std::ofstream out(dir + "/" + name + ".raw", std::ios::binary);
    out.write(reinterpret_cast<const char*>(c.data), c.total() * c.elemSize());
    manifest << name << " " << kind << " " << c.rows << " " << c.cols << " " << c.elemSize() << "\n";
}

int main(int argc, char** argv) {
    if (argc != 4) {
        std::cerr << "usage: jss_dump CONFIG.json PROGRAM.txt OUT_DIR" << std::endl;
        return 2;
    }
    std::ifstream config(argv[1]);
    std::ifstream program(argv[2]);
    if (!config.is_open() || !program.is_open()) {
        std::cerr << "cannot open config or program" << std::endl;
        return 2;
    }
    std::string dir = argv[3];
    json c = json::parse(config);
    std::string arch_name = c["architecture"];
    Parser& parser = Parser::get_instance();
    rttr::variant arch = parser.create_instance(arch_name, c[arch_name]);
    Instructions instructions = parser.parse_instructions(arch, program);
    parser.execute_instructions(instructions, arch);
    std::shared_ptr<SCAMP5> s = arch.get_value<std::shared_ptr<SCAMP5>>();
    std::ofstream manifest(dir + "/manifest.txt");
    for (const char* name : {"PIX", "NEWS", "A", "B", "C", "D", "E", "F"}) {
        dump(dir, name, 'a', s->pe->get_analogue_register(name)->read(), manifest);
    }
    for (const char* name : {"FLAG", "R0", "R1", "R2", "R3", "R4", "R5", "R6", "R7", "R8", "R9", "R10", "R11", "R12"}) {
        dump(dir, name, 'd', s->pe->get_digital_register(name)->read(), manifest);
    }
    return 0;
}
